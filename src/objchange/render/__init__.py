"""Pictures, detection outputs and the HTML report."""
