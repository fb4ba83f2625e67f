"""CLI commands: each module has configure_parser(parser) and run(args, config) -> int."""
