"""A stand-in for cli.progress that presses Ctrl-C, as Ctrl-C would between two batch calls: its
update() raises KeyboardInterrupt once the work reported reaches `work` units (a job's progress
unit: simulation steps for the sweep, periods or values for the others)."""


class Interrupt:
    def __init__(self, work):
        self.left = work

    def __call__(self, *args, **kwargs):
        return self

    def update(self, k):
        self.left -= k
        if self.left <= 0:
            raise KeyboardInterrupt

    def close(self):
        pass
