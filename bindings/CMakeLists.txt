# The Python module is added by the batch-environment work (issue 3).
