"""Jobs: the persistent store, the workers that run its jobs, and their leases."""
