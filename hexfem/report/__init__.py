"""The report: pyvista off-screen renders (render), matplotlib figures (plots), numbers as text
for tables and CSV (numbers) and the HTML + PDF document with its templates (document, templates/)."""
