"""The studies: commands that run many runs to answer one question (threshold.py: where
transport stops). Above the runner and the batch engine (sweep.py) they drive."""
