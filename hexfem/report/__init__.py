"""The report: pyvista off-screen renders (render), matplotlib figures (plots), the interactive
3-D view (viewer) and the HTML + PDF document with its templates (document, templates/)."""
