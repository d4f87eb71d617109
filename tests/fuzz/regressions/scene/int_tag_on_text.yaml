format_version: 1
name: regression
table: {height_m: !!int abc}
