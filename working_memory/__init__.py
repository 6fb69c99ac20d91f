"""Working Memory: the persistent store of a scene's explored knowledge and the planner query API. (Issue 3.)"""
