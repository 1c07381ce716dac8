"""StyleG1 training and evaluation code (importable; entry points are ``python -m training.<name>``)."""
