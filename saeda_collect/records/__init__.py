"""Every session and dataset document saeda stores, as frozen keyword-only records: parsed
once, written back as read.

`session` holds a session folder's attributes, `dataset` a dataset's root and session
groups (and the windows those hold), `fields` the field checks every parse goes through
(saeda_model's window transform and checkpoint fields use them too). tests/test_records.py
checks that zarr attributes are read only by a record's parse, and that no module outside
this package subscripts a key only these documents use.
"""
