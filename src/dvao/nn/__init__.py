"""dvao.nn"""
