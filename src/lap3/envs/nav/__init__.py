"""2-D continuous navigation tasks (MazeS3, FourRooms, SelectObj; SPEC 2.1, appendix H.1)."""
