"""Gray-box identification: problems, the cost of eq. 3.12/4.1, IPOPT multistart, results."""
