"""The compiler phase-ordering environment (appendix H.2; docs/tasks.md §10): LLVM 19 pass
sequences applied to nine self-checking C programs, measured by executed instructions."""
