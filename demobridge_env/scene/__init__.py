"""Scene specs (YAML, format_version 1), their loader, mesh handling, and the MJCF compiler."""
