"""dvatune service layer: the command line now; the HTTP API and job store build on it."""
