"""A stand-in for cli.progress that presses Ctrl-C: its update() raises KeyboardInterrupt on its
n-th call (a sweep dwell makes two calls), as Ctrl-C would between two batch calls."""


class Interrupt:
    def __init__(self, n):
        self.n = n

    def __call__(self, *args, **kwargs):
        return self

    def update(self, k):
        self.n -= 1
        if self.n == 0:
            raise KeyboardInterrupt

    def close(self):
        pass
