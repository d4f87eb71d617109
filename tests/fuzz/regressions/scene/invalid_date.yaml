format_version: 1
name: regression
table: {height_m: 2001-02-30}
