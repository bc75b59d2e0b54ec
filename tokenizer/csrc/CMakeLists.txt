# NOMINSIZE: nanobind would otherwise add -Os after -O3, slowing the hot loops.
nanobind_add_module(tokenizer_native NB_STATIC NOMINSIZE bindings.cpp context.cpp plan_tokens.cpp)
set_target_properties(tokenizer_native PROPERTIES OUTPUT_NAME _native)
target_link_libraries(tokenizer_native PRIVATE mapf_core)
install(TARGETS tokenizer_native LIBRARY DESTINATION tokenizer)
