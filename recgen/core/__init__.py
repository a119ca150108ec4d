"""The shared values every stage speaks: the drive, its units and limits, the filter
contract, the names, the errors and the advice they carry.

No module here imports a pipeline stage; the import contracts keep it so.
"""
