// The body of every core/ link check (core/CMakeLists.txt): each folder's library linked
// whole with only the libraries it declares, so a call into an undeclared folder is an
// undefined reference at build time, not a surprise in some later binary.
int main() { return 0; }
