"""Reports and plots (figures in the style of the thesis)."""
