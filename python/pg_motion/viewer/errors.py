"""The one kind of error the viewer raises itself. It carries a SQLSTATE like Postgres' own errors,
so that the page shows every failure the same way: the message, its SQLSTATE, a hint."""


class ViewerError(Exception):
    """A request the viewer refuses: `sqlstate` is the code Postgres would give the same fault
    (42703 for a missing column, 54000 for a file over a limit, ...)."""

    def __init__(self, sqlstate, message, hint=None, status=400):
        super().__init__(message)
        self.sqlstate = sqlstate
        self.message = message
        self.hint = hint
        self.status = status
