"""Allocates memory until the limit, catching MemoryError and trying again."""
def __getattr__(name):
    def f(*args, **kwargs):
        hoard = []
        while True:
            try:
                hoard.append(bytearray(256 << 20))
            except MemoryError:
                hoard.append(bytearray(1 << 20))
    return f
