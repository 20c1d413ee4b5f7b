"""Views: tables and files, plots, meshcat, timing, notebooks and reports."""
