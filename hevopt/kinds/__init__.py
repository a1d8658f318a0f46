"""Design-problem kinds: each module parses, solves, writes and summarises one kind."""
