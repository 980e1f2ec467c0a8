"""One module per subcommand; `delaysyn.cli` registers them. No mathematics here."""
