"""The front ends: the command line (:mod:`.commands`), its file-level jobs (:mod:`.jobs`), the
batch converter (:mod:`.batch`) and the tuning of the processes they own (:mod:`.heap`)."""
