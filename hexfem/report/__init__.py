"""The report: pyvista off-screen renders (render), matplotlib figures (plots) and the HTML +
PDF document with its templates (document, templates/)."""
