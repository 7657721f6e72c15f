"""Every document saeda stores, as frozen keyword-only records: parsed once, written back as read.

`session` holds a session folder's attributes, `dataset` a dataset's root and session
groups (and the windows those hold), `fields` the checks every parse goes through.
Nothing outside this package (and saeda_model's run and transform records) subscripts a
stored document by key: tests/test_records.py checks it.
"""
