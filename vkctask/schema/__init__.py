"""Building blocks of the spec language shared by the spec models and the kind modules: the
strict base model, fixed-length vectors, time-varying targets, the fields every constraint kind
shares. Nothing here imports the rest of vkctask, so a kind module can define its spec model
without importing the spec package (which assembles the language from the registered kinds).
"""
