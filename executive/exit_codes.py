"""Process exit codes of ``python -m executive.run``."""
EXIT_OK = 0  # the tree succeeded
EXIT_FAILED = 1  # the tree failed, or a deliberate error or a hung backend stopped the episode (the summary says why)
EXIT_USAGE = 2  # unknown tree, bad option value, missing weights, --out a file or not writable
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_TERMINATED = 143  # SIGTERM (128 + 15): halted like Ctrl-C, grippers open, trace and summary written
