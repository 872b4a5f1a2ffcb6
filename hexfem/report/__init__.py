"""The report: pyvista off-screen renders (render), matplotlib figures (plots), the interactive
3-D view (viewer), numbers as text for tables and CSV (numbers) and the HTML + PDF document with
its templates (document, templates/)."""
