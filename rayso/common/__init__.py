"""What every stage shares: config loading, names, seeding, io, statistics, console lines."""
