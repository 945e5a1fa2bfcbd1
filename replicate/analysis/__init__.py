"""Reading and analysing MCAP logs of runs."""
