"""The collaborative assembly: the skill learned from one demonstration, and the task's steps
(the worker places the bar, the robot inserts the bolt and holds it, the worker adds the
second bar and the nut, the robot lets go)."""
