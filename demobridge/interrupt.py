"""What the command prints when Ctrl-C stops it (shared by ``entry`` and ``cli``)."""

INTERRUPTED = "demobridge: interrupted (files already written are complete)"
