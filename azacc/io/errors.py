"""The error of the binary readers (ASTERIX datablocks, packet captures): bytes that are not what
their format says, at a byte offset. Readers turn it into a `PlotFileError` naming the file."""


class DecodeError(ValueError):
    """`message` about the bytes at `offset` (of the file, or of the data being decoded)."""

    def __init__(self, offset: int, message: str):
        super().__init__(f"byte {offset}: {message}")
        self.offset, self.message = offset, message
