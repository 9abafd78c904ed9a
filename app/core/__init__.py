"""What both loops share: the simulation, pushes, one Session, one episode, the recorder."""
