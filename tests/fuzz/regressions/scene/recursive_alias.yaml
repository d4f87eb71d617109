format_version: 1
name: regression
name2: &a [*a]
