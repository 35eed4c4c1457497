"""Patient data: where it lives, how it is written safely, the session log.

Patients are known by a pseudonymous ID only. Folders are created 0700 and files 0600.
"""
