format_version: 1
name: regression
? [a]
: 1
