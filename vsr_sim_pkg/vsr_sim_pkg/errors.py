"""The one exception type for bad user input.

Every parser and validator in the project raises :class:`VsrInputError` with a one-line message
that names the bad value and what is allowed; the CLI turns it into ``vsr: error: …`` and exit
code 2, so no bad input ever ends in a traceback.
"""


class VsrInputError(ValueError):
    """Bad user-supplied input (a name, a number, a file); the message is shown to the user."""
