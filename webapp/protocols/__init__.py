"""Acceptance protocols: a loop's (or an assessment's) acceptance criteria, the protocol that
judges a run and a measured step test by them, its acceptance with the SHA-256 of its content
and evidence, amendments as new versions, and the check of a PDF against its hash."""
