"""Study data out: long-format tables, file writers, the data dictionary, and re-import."""
