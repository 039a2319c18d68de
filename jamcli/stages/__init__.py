"""The stages: one module per stage, each a ``runner.Stage`` that reads its input stores, calls
the physics and writes its store; ``registry`` says what each stage reads, writes and needs."""
