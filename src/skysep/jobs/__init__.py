"""One module per command: each reads its inputs, runs the layers and writes one output folder
atomically (``skysep <command>`` parses options and calls a job)."""
