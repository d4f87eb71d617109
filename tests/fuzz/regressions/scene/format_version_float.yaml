format_version: 1.0
name: regression
