/*
 * pil_prefix.h: the generated controller's names from its --prefix, for the PIL and cycle harnesses.
 * Build with -DPIL_PREFIX=name -DPIL_PREFIX_UC=NAME (default lqrdob); API(_step) is name_step,
 * MACRO(_NX) is NAME_NX, and the generated header name.h is included.
 */
#ifndef PIL_PREFIX_H
#define PIL_PREFIX_H

#ifndef PIL_PREFIX
#define PIL_PREFIX lqrdob
#define PIL_PREFIX_UC LQRDOB
#endif
#define PIL_CAT_(a, b) a##b
#define PIL_CAT(a, b) PIL_CAT_(a, b)
#define PIL_STR_(a) #a
#define PIL_STR(a) PIL_STR_(a)
#define API(name) PIL_CAT(PIL_PREFIX, name)
#define MACRO(name) PIL_CAT(PIL_PREFIX_UC, name)

#include PIL_STR(PIL_PREFIX.h)

#endif /* PIL_PREFIX_H */
