"""Experiments that produce tables, plots and reports (thin entry points over the library)."""
