"""dvatune service layer: the command line, the HTTP API, the job store and its workers,
catalogue (batch) runs and their reports, the paper reproduced; a thin shell over `optim`
and `solver`."""
