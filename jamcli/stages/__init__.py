"""One module per subcommand: read inputs, call physics, write a store."""
