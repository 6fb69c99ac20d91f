"""A-priori object classes (the Atlas): YAML data, loader and schema. (Issue 3.)"""
