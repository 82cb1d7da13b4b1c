"""2-D continuous navigation tasks (MazeS3, FourRooms, SelectObj; appendix H.1, docs/tasks.md)."""
