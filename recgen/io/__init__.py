"""Files: atomic writes and the output-folder swap, the bundled resources, JSON
output and progress on stderr.
"""
