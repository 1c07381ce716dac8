"""StyleG1 generator node package."""
